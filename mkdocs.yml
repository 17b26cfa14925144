site_name: otshare
site_description: Multi-task RL that shares replay experience across tasks, weighted by optimal-transport distances
docs_dir: docs
site_dir: site
theme:
  name: readthedocs
strict: true
validation:
  links:
    not_found: warn
    anchors: warn
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            members_order: source
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            show_signature_annotations: false
            filters: ["!^_"]
nav:
  - Home: index.md
  - Guides:
      - OT distances: ot.md
      - Tasks: envs.md
      - Learners: agents.md
      - Training with sharing: train.md
      - Comparing rules: compare.md
      - Protection: protection.md
      - Beyond the thesis: beyond.md
      - Reproducing the thesis: reproduce.md
      - Performance: performance.md
      - Testing: testing.md
      - Architecture: architecture.md
  - API reference:
      - OT distances: api/ot.md
      - Tasks: api/envs.md
      - Learners: api/agents.md
      - Sharing: api/sharing.md
      - Training: api/train.md
      - Experiments: api/experiments.md
      - Configuration: api/config.md
  - Results: results.md
