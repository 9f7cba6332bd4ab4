methods: [pmpc, pmpc_nominal, rmpc, lmpc]
objects: [cube, cylinder, sphere]
masses: [1.0, 2.0]
frictions: [0.05, 0.1, 0.2]
goals: 20
radius: [0.08, 0.12]
seed: 7647
duration: 20.0
station: dual_arm
workers: 2
out: /work/main/docs/results/table2_7647
backend: local
ray_address: ''
quick: false
scenario: /work/main/docs/results/table2_7647/base_scenario.yaml
policy: ''
max_episodes: 0
log_rate_hz: 10.0
