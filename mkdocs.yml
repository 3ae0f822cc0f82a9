# The documentation site: `pip install ".[docs]" && mkdocs build --strict` writes it to site/.
# --strict turns every warning into a failure: a link to a missing page or anchor, a reference
# the API pages cannot resolve, a docstring griffe cannot parse. .ci/run builds it that way.
site_name: activefiber
site_description: A flexible fiber in an active fluid (Weady, Stein, Zidovska & Shelley), Rust engine and Python package
docs_dir: docs
site_dir: site
# tables the reproduction writes beside its figures: shipped with the site, not pages of it
not_in_nav: |
  figures/**/*.md
theme:
  name: material
  features: [navigation.sections, search.highlight, content.code.copy]
plugins:
  - search
  - autorefs
  - mkdocstrings:
      handlers:
        python:
          # read from the source tree by static analysis (no compiled engine needed); the
          # extension's signatures come from its stub, activefiber/_engine.pyi
          paths: [python]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: true
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
nav:
  - Home: index.md
  - Model:
      - The model and its discretization: model.md
      - The fiber: fiber.md
      - Immersed boundary: ib.md
      - Spherical confinement: sphere.md
      - The Bingham closure: closure.md
      - Time stepping: time.md
      - Linear stability: stability.md
  - Using it:
      - Scenes: scenes.md
      - The run file and ParaView: output.md
      - Analysis: analysis.md
      - Parameter sweeps: sweeps.md
      - Errors: errors.md
  - Results:
      - Reproducing the paper: reproduction.md
      - Verification: verification.md
      - Performance: performance.md
  - API reference:
      - activefiber: api/activefiber.md
      - Scenes and runs: api/scene.md
      - Run files: api/output.md
      - Analysis: api/analysis.md
      - Closure: api/closure.md
      - Stability: api/stability.md
      - Grid, kernels, fiber: api/numerics.md
      - Figures, sweeps, ParaView: api/tools.md
      - The compiled engine: api/engine.md
