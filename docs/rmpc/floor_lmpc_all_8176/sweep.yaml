methods: [lmpc]
objects: [cube, cylinder]
masses: [1.0, 2.0]
frictions: [0.2]
goals: 10
radius: [0.08, 0.12]
seed: 8176
duration: 20.0
station: dual_arm
workers: 2
out: /work/t9/dev/floor_lmpc_all
backend: local
ray_address: ''
quick: false
scenario: /work/t9/dev/floor_lmpc_all/base_scenario.yaml
policy: ''
max_episodes: 0
log_rate_hz: 10.0
