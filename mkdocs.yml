# The documentation site: `mkdocs serve` to read it, `mkdocs build --strict` to check it
# (tests/test_docs.py builds it; pip install -e '.[docs]', which '.[test]' includes).
site_name: trajgen
site_description: Smooth, checked joint trajectories for Dynamixel robot arms
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  gen_cli.py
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
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
            heading_level: 3
nav:
  - Home: index.md
  - Quick start: quickstart.md
  - Motion files and curve kinds: motion-files.md
  - Robots and your own arm: robots.md
  - The emulator and a real Dynamixel bus: dynamixel.md
  - Live motion and its protocol:
      - The protocol: live.md
      - The online planner: live-planner.md
      - Realtime scheduling: live-realtime.md
  - Teaching: teach.md
  - Tool space: tool-space.md
  - "Smoothness: C2 and jerk limits":
      - C2 and jerk limits: smoothness.md
      - Jerk-limited timing through waypoints: jerk-timing.md
  - Checks, exit codes and tolerances: checks.md
  - Feed-forward: feedforward.md
  - Identifying an arm: identify.md
  - The curve editor: editor.md
  - Bridges:
      - ROS 2: bridges/ros2.md
      - Rerun: bridges/rerun.md
      - LeRobot: bridges/lerobot.md
  - Long runs: long-runs.md
  - How it works: how-it-works.md
  - Testing trajgen: testing.md
  - Reference:
      - Command line: cli.md
      - The CLI grammar: cli-grammar.md
      - Python API: api.md
  - Benchmarks: benchmarks.md
