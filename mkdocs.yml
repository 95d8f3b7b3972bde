site_name: mjcorridor
site_description: A multi-UAV air-corridor simulator (batched kinematics and MuJoCo physics), the TransRL trainer and the paper's evaluation protocol.
docs_dir: docs
exclude_docs: |
  hooks/
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
hooks:
  - docs/hooks/cli_reference.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            show_source: false
            show_root_heading: true
            heading_level: 3
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - Corridors, routes and episodes: concepts/routes.md
      - Observations, actions and events: concepts/observations.md
      - Obstacles and scenarios: concepts/obstacles.md
      - Corridor networks: concepts/networks.md
      - Traffic flow: concepts/traffic.md
      - Kinematic and physics modes: concepts/modes.md
      - Weather, gusts and the SI regime: weather.md
      - The safety filter (runtime assurance): safety.md
  - How-to guides:
      - Train a policy: howto/train.md
      - Evaluate your own policy: howto/evaluate.md
      - Measure capacity: howto/capacity.md
      - Compare the modes: howto/compare-modes.md
      - Fly quadrotors: howto/quadrotors.md
      - Edit scenes: howto/scenes.md
      - Render and watch live: howto/watch.md
      - Other RL libraries: howto/other-libraries.md
      - Scale out on Ray: howto/ray.md
  - Benchmarks and results:
      - Overview and regenerating: results/index.md
      - The paper's figures: results/paper.md
      - Dense traffic with obstacles: results/obstacles.md
      - Corridor networks: results/networks.md
      - Capacity: results/capacity.md
      - Modes and quadrotors: results/modes.md
      - Training speed: results/training.md
      - Simulator speed: results/speed.md
      - BenchMARL baselines: results/baselines.md
  - Design: design.md
  - Changelog: changelog.md
  - Reference:
      - Python API: reference/api.md
      - Command line: reference/cli.md
