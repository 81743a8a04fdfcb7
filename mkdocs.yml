# The documentation site: `mkdocs build --strict` (make test runs it, offline) or
# `mkdocs serve`. Guide pages and the generated reports live under docs/; the API
# reference comes from the docstrings (docs/api.md lists the modules, in one place).
site_name: pso_mujoco
site_description: MuJoCo testbed for a PSO-based adaptive hybrid force controller
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  font: false  # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
markdown_extensions:
  - tables
  - admonition
  - attr_list
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: info
    unrecognized_links: warn
nav:
  - Home: index.md
  - Guide:
      - Physics: physics.md
      - Controller: controller.md
      - Bring your own: bring-your-own.md
      - The main job: job.md
      - Adaptive against frozen: compare.md
      - The plant file: plant-file.md
      - Identification: identification.md
      - Studies and Ray: studies.md
      - The dm_control environment: environment.md
      - Viewer and Gymnasium: viewer.md
      - The rig: rig.md
      - The rig protocol: rig-protocol.md
      - Firmware: firmware.md
      - Testing and benchmarks: testing.md
      - Project layout: layout.md
  - Reports:
      - Reproduction of the paper: reports/reproduction.md
      - Benchmark of the tuners: reports/benchmark.md
      - Hardware realism: reports/realism.md
      - Performance: reports/performance.md
  - API reference: api.md
hooks:
  - mkdocs_hooks.py
