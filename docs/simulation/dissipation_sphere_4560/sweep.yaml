methods: [pmpc, rmpc, lmpc]
objects: [sphere]
masses: [1.0, 2.0]
frictions: [0.1, 0.2, 0.25]
goals: 3
radius: [0.08, 0.12]
seed: 4560
duration: 10.0
station: dual_arm
workers: 1
out: /work/t12/sph_4560
backend: local
ray_address: ''
quick: false
scenario: /work/t12/sph_4560/base_scenario.yaml
policy: ''
max_episodes: 0
log_rate_hz: 10.0
