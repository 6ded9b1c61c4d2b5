site_name: taichirod
site_description: Dynamics of thin, twisted, elastic rods (Klapper 1996) on Taichi kernels
docs_dir: docs
site_dir: build/site        # build/ is git-ignored
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

exclude_docs: |
  gen_reference.py
  hooks.py
  perf/*.txt

hooks:
  - docs/hooks.py

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: [!relative $config_dir]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            show_symbol_type_heading: true
            members_order: source
            docstring_style: google
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2

nav:
  - Home: index.md
  - User guide:
      - Installation: guide/installation.md
      - Quickstart: guide/quickstart.md
      - Scene files: guide/scenes.md
      - Command line: guide/cli.md
      - Python API: guide/python.md
      - Output folders and ParaView: guide/output.md
      - Sweeps (Dask): guide/sweeps.md
      - Rendering and plots: guide/rendering.md
      - Stability (modes): guide/modes.md
  - Physics and numerics:
      - The model: physics/model.md
      - The discrete scheme: physics/scheme.md
      - Integrators (RK4, IMEX): physics/integrators.md
      - Tension and constraints: physics/tension.md
      - Contact: physics/contact.md
      - Ends: physics/ends.md
      - Rest curvature: physics/rest_curvature.md
      - Rods in water: physics/overdamped.md
      - Units: physics/units.md
      - Thermal sampling: physics/thermal.md
  - Reference:
      - Scene file keys: reference/scene.md
      - Command line: reference/cli.md
      - Python API: reference/api.md
  - Validation: validation.md
  - Performance: performance.md
  - Architecture: architecture.md
  - Testing: testing.md
  - Contributing: contributing.md
  - Changelog: changelog.md
