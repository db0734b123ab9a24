# The documentation site: `make docs` builds it into site/ (strict: a broken link or a page missing from the
# nav fails); `make test` builds it too. Nothing is fetched at build time (no web fonts, no CDN).
site_name: dirigent
site_description: DIRIGENt (IJCAI 2025) for the NICOL robot - a conditional diffusion model from one RGB frame to joint values
repo_url: https://github.com/dirigent/dirigent
edit_uri: ""
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  benchmarks/
  results/
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

theme:
  name: material
  font: false
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Your recordings: recordings.md
  - Your robot: robot.md
  - Live imitation and safety: imitation.md
  - The paper's study: study.md
  - Training at scale: training.md
  - Recording in shards: sharding.md
  - Pretrained model (nicol-sim): pretrained.md
  - Reference:
      - Command line: reference/cli.md
      - Dataset format: reference/dataset.md
      - Model and presets: reference/model.md
      - The simulator: reference/simulator.md
      - Simulator design: simulator.md
      - Python API: reference/api.md
  - Results: results.md
  - Research notes:
      - The demo on four CPU kinds: research/demo-runs.md
      - The unseen person's depth axis: research/depth.md
      - Learning per CPU minute: research/learning-curve.md
      - Speed: research/speed.md
  - Architecture: architecture.md
