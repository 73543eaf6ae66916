site_name: jaxcontinuum
site_description: A differentiable JAX engine for the mechanics of continuum robots.
docs_dir: docs
strict: true
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow
  palette:
    - scheme: default
      toggle:
        icon: material/weather-night
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/weather-sunny
        name: Light mode

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
      toc_depth: 3
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      check_paths: true

plugins:
  - search
  - mkdocs-jupyter:
      # The notebooks are stored executed (the slow test stage runs them); the site shows
      # them as they are and never re-executes them.
      execute: false
      cache: false  # no .cache/ written into the checkout
      include: ["notebooks/*.ipynb"]
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            # The docstrings are markdown with `**Arguments:**` / `**Returns:**` sections
            # (the equinox style), not Google or NumPy sections: render them as markdown.
            docstring_style: null
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: false
            separate_signature: true
            show_bases: false
            members_order: source
            heading_level: 3
            filters: ["!^_"]
            show_if_no_docstring: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The shared layer: shared-layer.md
  - Models:
      - Cosserat rod: models/rod.md
      - TakoBot (lumped): models/takobot.md
      - Constant curvature and MINIR-II: models/arc.md
      - Snake vertebrae: models/snake.md
      - Calibration from motion capture: models/calibration.md
  - Command line: cli.md
  - Robot files: robot-files.md
  - Exports and viewer: export.md
  - Verification: verification.md
  - Performance: performance.md
  - Gallery:
      - gallery.md
      - notebooks/dong2025.ipynb
      - notebooks/takobot.ipynb
      - notebooks/minir2.ipynb
      - notebooks/snake.ipynb
      - notebooks/ftdcr_v4_calibration.ipynb
  - API reference:
      - api/index.md
      - Equilibrium layer: api/equilibrium.md
      - Batches and sweeps: api/batches.md
      - Inverse kinematics and trajectories: api/ik.md
      - Calibration: api/calibration.md
      - jaxcontinuum.rod: api/rod.md
      - jaxcontinuum.lumped: api/lumped.md
      - jaxcontinuum.arc: api/arc.md
      - jaxcontinuum.vertebra: api/vertebra.md
      - jaxcontinuum.presets: api/presets.md
      - jaxcontinuum.io: api/io.md
      - jaxcontinuum.export: api/export.md
      - jaxcontinuum.plot: api/plot.md
  - Changelog: changelog.md
