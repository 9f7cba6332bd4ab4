methods: [rmpc, lmpc]
objects: [cube, cylinder, sphere]
masses: [1.0, 2.0]
frictions: [0.05, 0.1, 0.2]
goals: 1
radius: [0.08, 0.12]
seed: 5775
duration: 10.0
station: dual_arm
workers: 1
out: docs/mpc/servo_adaptive_5775_before
backend: local
ray_address: ''
quick: false
scenario: docs/mpc/servo_adaptive_5775_before/base_scenario.yaml
policy: ''
max_episodes: 0
log_rate_hz: 10.0
