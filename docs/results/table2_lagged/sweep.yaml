methods: [pmpc, pmpc_nominal, rmpc, lmpc]
objects: [cube, cylinder, sphere]
masses: [1.0, 2.0]
frictions: [0.05, 0.1, 0.2]
goals: 20
radius: [0.08, 0.12]
seed: 2718
duration: 20.0
station: dual_arm
workers: 2
out: docs/results/table2_lagged
backend: local
ray_address: ''
quick: false
scenario: docs/results/table2_lagged/base_scenario.yaml
policy: package://dart_drake/policies/lmpc_policy.pt
max_episodes: 0
log_rate_hz: 10.0
