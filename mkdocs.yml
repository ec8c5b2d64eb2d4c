# The documentation site: `pip install -e ".[docs]"`, then `mkdocs serve` (live) or
# `mkdocs build --strict` (what CI runs; every warning is an error).
site_name: jaxdp
site_description: >-
  Differentiable, batchable dynamic-programming anti-sway trajectory planning for forestry
  cranes, in JAX
docs_dir: docs
strict: true
# The hook is code, not a page or an asset of the site.
exclude_docs: |
  hooks/
# Broken links and anchors between pages fail the strict build too.
validation:
  links:
    not_found: warn
    unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - toc.follow
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

# docs/hooks/results.py: the results page from experiments/ (read only), the figures copied
# into the site, the table of top-level names on the API index.
hooks:
  - docs/hooks/results.py
  - docs/hooks/cli_help.py

watch:
  - jaxdp
  - experiments

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.arithmatex:
      generic: true
  # --8<-- "CHANGELOG.md" on the changelog page; a missing file is not an error (the hook
  # then says so on the page).
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: false

extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js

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
              # Docstrings write several parameters on one line ("q, qd, u: ...") and give
              # shapes and units in words instead of types.
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            members_order: source
            filters: public
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: false
            separate_signature: true
            heading_level: 2
            merge_init_into_class: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The model: model.md
  - The planners: planners.md
  - The simulator: simulator.md
  - Sweeps: sweeps.md
  - Minimum-time search: tf-search.md
  - Robustness: robustness.md
  - The work cycle: cycle.md
  - Verdicts and exit codes: verdicts.md
  - Performance: performance.md
  - Results: results.md
  - Command line: cli.md
  - Architecture: architecture.md
  - Changelog: changelog.md
  - API reference:
      - api/index.md
      - jaxdp.model: api/model.md
      - jaxdp.integrate: api/integrate.md
      - jaxdp.planning: api/planning.md
      - jaxdp.metrics: api/metrics.md
      - jaxdp.limits: api/limits.md
      - jaxdp.control: api/control.md
      - jaxdp.simulator: api/simulator.md
      - jaxdp.fleet: api/fleet.md
      - jaxdp.search: api/search.md
      - jaxdp.cycle: api/cycle.md
      - jaxdp.cli: api/cli.md
      - jaxdp.batching: api/batching.md
      - jaxdp.validation: api/validation.md
      - jaxdp.io: api/io.md
      - jaxdp.plotting: api/plotting.md
      - jaxdp.experimental: api/experimental.md
