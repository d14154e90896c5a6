site_name: aerolearn
site_description: Optimization-based learning control of multirotor drones
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: light mode
hooks:
  - docs/hooks.py
exclude_docs: |
  gen_figures.py
  hooks.py
  figures/figures.json
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            docstring_section_style: list
            show_source: false
            show_submodules: true
            show_root_heading: false
            show_root_toc_entry: false
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            separate_signature: true
            show_signature_annotations: true
            merge_init_into_class: true
nav:
  - Quick start: index.md
  - Tutorials:
      - "Ch. 3: NMPC with NMHE": nmhe.md
      - "Ch. 3: the OCP core": ocp.md
      - "Ch. 3-4: cascade NMPC-NMHE": cascade.md
      - "Ch. 4: SL-FLC": slflc.md
      - "Ch. 5: GP-NMPC": gp.md
      - "Ch. 6: safe NMPC tuning": tuning.md
  - Guides:
      - Experiments and scenarios: experiments.md
      - How hard is the simulated world: world.md
      - Fault campaign: faults.md
      - Bring your own drone: own-drone.md
      - Gymnasium environments: envs.md
      - Flight logs: logs.md
      - Learn from your flight log: learn-from-log.md
      - Architecture: architecture.md
  - API reference:
      - "aerolearn.interfaces, aerolearn.log": api/foundation.md
      - aerolearn.models: api/models.md
      - aerolearn.ocp: api/ocp.md
      - aerolearn.control: api/control.md
      - aerolearn.estimation: api/estimation.md
      - aerolearn.learning: api/learning.md
      - aerolearn.sim: api/sim.md
      - aerolearn.scenarios: api/scenarios.md
      - aerolearn.recipes: api/recipes.md
      - aerolearn.tuning: api/tuning.md
      - aerolearn.io: api/io.md
      - aerolearn.envs: api/envs.md
      - aerolearn.experiments: api/experiments.md
