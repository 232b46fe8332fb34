# The manual: `pip install -e ".[docs]"`, then `mkdocs serve` (live preview at
# http://127.0.0.1:8000) or `mkdocs build --strict` (what CI runs: a broken
# link, a missing page or anchor, or an API directive that does not resolve
# fails the build).
site_name: flagenv
site_description: >-
  Gymnasium environments in which an agent steers a micro-swimmer by switching
  the height or stiffness of its mastigonemes, over a 2D Stokeslet /
  Euler-Bernoulli solver (after Namdeo et al. 2011).
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      primary: indigo
      toggle: {icon: material/brightness-4, name: Light mode}

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  not_found: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true

nav:
  - Home: index.md
  - Tasks:
      - Reach: tasks/reach.md
      - Shuttle: tasks/shuttle.md
      - Navigate: tasks/navigate.md
      - Transit: tasks/transit.md
  - Manual:
      - The 1-D environments: envs.md
      - Stiffness switching: stiffness.md
      - Steering in two dimensions: steering.md
      - Training agents: training.md
      - Benchmark protocol and tables: benchmark.md
      - Physics and validation: physics.md
      - Validation tables: validation.md
      - Flexible hairs: flexible.md
      - Channel walls: walls.md
      - Rows of different rigidity between walls: channel_stiffness.md
      - The fidelity ladder: fidelity.md
      - The fidelity bench, full table: fidelity/bench.md
      - Speed: speed.md
      - Reproducing every figure: figures.md
      - Libraries and layout: libraries.md
  - API reference:
      - Physics: api/physics.md
      - Fidelity ladder: api/fidelity.md
      - Environments: api/envs.md
  - Versions and changelog: versions.md
