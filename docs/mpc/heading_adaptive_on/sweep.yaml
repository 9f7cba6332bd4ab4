methods: [rmpc]
objects: [cylinder]
masses: [1.0, 2.0]
frictions: [0.05, 0.1, 0.2]
goals: 1
radius: [0.08, 0.12]
seed: 2026
duration: 10.0
station: dual_arm
workers: 2
out: /work/t8/adap_head
backend: local
ray_address: ''
quick: false
scenario: /work/t8/adap_head/base_scenario.yaml
policy: ''
max_episodes: 0
log_rate_hz: 10.0
