methods: [pmpc]
objects: [cube, cylinder]
masses: [1.0, 2.0]
frictions: [0.2, 0.25]
goals: 3
radius: [0.08, 0.12]
seed: 5150
duration: 6.0
station: dual_arm
workers: 2
out: /work/t8/prec_head
backend: local
ray_address: ''
quick: false
scenario: /work/t8/prec_head/base_scenario.yaml
policy: ''
max_episodes: 0
log_rate_hz: 10.0
