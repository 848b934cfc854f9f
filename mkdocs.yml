# The documentation site: `mkdocs build --strict` (tests/test_docs.py runs it in `make test`).
site_name: ioext-pin
site_description: Input-output extension of underactuated robots (Mizzoni, Afifi, Franchi)
docs_dir: docs
exclude_docs: |
  _ext/
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            show_submodules: false
            show_if_no_docstring: false
            filters: ["!^_"]
            extensions:
              - docs/_ext/rest_roles.py:RestRoles
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Commands and conventions: cli.md
  - Platforms: platforms.md
  - Check & proof: check.md
  - Maps: maps.md
  - Verify: verify.md
  - Simulate & studies: simulate.md
  - Playback, report, demo: playback.md
  - Export: export.md
  - Flight logs & PX4: flightlogs-px4.md
  - Manipulators: manipulators.md
  - Python API (notebooks): python-api.md
  - Security: security.md
  - Performance: performance.md
  - Paper readings: paper-readings.md
  - Architecture: architecture.md
  - API reference:
      - api/index.md
      - ioext_pin, cli, report, pipeline: api/toplevel.md
      - commands: api/commands.md
      - studies: api/studies.md
      - viz: api/viz.md
      - linear: api/linear.md
      - export: api/export.md
      - flightlog: api/flightlog.md
      - sim: api/sim.md
      - px4: api/px4.md
      - gamma: api/gamma.md
      - platforms: api/platforms.md
      - engine: api/engine.md
      - foundations: api/foundations.md
