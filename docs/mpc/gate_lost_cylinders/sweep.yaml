methods: [pmpc]
objects: [cylinder]
masses: [1.0, 2.0]
frictions: [0.1, 0.2, 0.25]
goals: 4
radius: [0.08, 0.12]
seed: 8938
duration: 6.0
station: dual_arm
workers: 1
out: /work/t9/dev/lost_cyl
backend: local
ray_address: ''
quick: false
scenario: /work/t9/dev/lost_cyl/base_scenario.yaml
policy: ''
max_episodes: 0
log_rate_hz: 10.0
