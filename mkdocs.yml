# The documentation site: `make docs` builds it into site/ offline, warnings as errors
# (MkDocs with the Material theme; the API reference from the docstrings by mkdocstrings,
# which reads the source with griffe and imports nothing).
site_name: possearch
site_description: Autonomous area search for targets when the sensor model is only partly known
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  gen_config_reference.py
use_directory_urls: false
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  font: false  # no web fonts: the site is built and read offline
validation:
  nav:
    omitted_files: info
  links:
    not_found: warn
    anchors: info
    absolute_links: info
    unrecognized_links: info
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
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            show_source: false
            docstring_style: numpy
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - The paper's reproduction: tutorials/paper.md
      - Robustness across the band: tutorials/robustness.md
      - A real area, from GeoJSON to the viewer: tutorials/geography.md
      - Flight plans for QGroundControl: tutorials/flight-plans.md
      - Live missions, MAVLink, the learning environment: tutorials/live.md
      - A drift search: tutorials/drift.md
  - How-to and guides:
      - Configuration: guides/configuration.md
      - Configuration reference: reference/configuration.md
      - Presets: reference/presets.md
      - Planners: guides/planners.md
      - Several drones: guides/fleets.md
      - Search theory (POS, effort, the optimum): guides/search-theory.md
      - Robust possibilistic maps: guides/robust-maps.md
      - Sweeps: guides/sweeps.md
      - The experiment database: guides/database.md
      - Running on a cluster: guides/cluster.md
  - Explanation:
      - Objects that drift (SPEC §12): drift.md
      - Robust maps (the write-up): robust.md
      - Assumptions: assumptions.md
      - Architecture: architecture.md
      - Performance: performance.md
      - The specification: SPEC.md
  - Extending: extending.md
  - API reference: reference/api.md
  - Development: development.md
  - Changelog: changelog.md
