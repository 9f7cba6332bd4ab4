methods: [rmpc]
objects: [cube, cylinder, sphere]
masses: [1.0, 2.0]
frictions: [0.05, 0.1, 0.2]
goals: 5
radius: [0.08, 0.12]
seed: 6161
duration: 8.0
station: dual_arm
workers: 1
out: docs/rmpc/given_6161
backend: local
ray_address: ''
quick: false
scenario: /work/dev/rmpc_given_6161/base_scenario.yaml
policy: ''
max_episodes: 0
log_rate_hz: 10.0
