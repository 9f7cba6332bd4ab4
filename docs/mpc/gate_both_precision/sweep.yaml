methods: [pmpc]
objects: [cube, cylinder]
masses: [1.0, 2.0]
frictions: [0.2, 0.25]
goals: 3
radius: [0.08, 0.12]
seed: 5150
duration: 6.0
station: dual_arm
workers: 1
out: /work/t9/dev/both_prec
backend: local
ray_address: ''
quick: false
scenario: /work/t9/dev/both_prec/base_scenario.yaml
policy: ''
max_episodes: 0
log_rate_hz: 10.0
