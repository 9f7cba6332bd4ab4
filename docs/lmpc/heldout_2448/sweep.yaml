methods: [pmpc, pmpc_nominal, rmpc, lmpc]
objects: [cube, cylinder, sphere]
masses: [1.0, 2.0]
frictions: [0.04, 0.08, 0.15, 0.25]
goals: 3
radius: [0.08, 0.12]
seed: 2448
duration: 10.0
station: dual_arm
workers: 2
out: /work/t13/heldout_2448
backend: local
ray_address: ''
quick: false
scenario: /work/t13/heldout_2448/base_scenario.yaml
policy: ''
max_episodes: 0
log_rate_hz: 10.0
