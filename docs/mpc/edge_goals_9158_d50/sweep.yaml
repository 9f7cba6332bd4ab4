methods: [pmpc, rmpc, lmpc]
objects: [cube, cylinder]
masses: [2.0]
frictions: [0.1, 0.2, 0.25]
goals: 4
radius: [0.12, 0.12]
goal_angles: [82.0, 98.0, 262.0, 278.0]
seed: 9158
duration: 8.0
station: dual_arm
workers: 1
out: /work/t13/edge_goals_9158_d50
backend: local
ray_address: ''
quick: false
scenario: /work/t13/edge_goals_9158_d50/base_scenario.yaml
policy: ''
max_episodes: 0
log_rate_hz: 10.0
