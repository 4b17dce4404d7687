# The documentation site: `make docs` builds it into site/ (mkdocs build --strict).
# The navigation is set below, in reading order: the home page, getting started (the README's
# walk-through, included by the hook: one source), the guides in the order a user needs them, the
# generated reference, the architecture for contributors.  Pages out of it (an example campaign's
# summary) are built, linked from a guide, and listed in not_in_nav.
# use_directory_urls: false: every link names its .html file, so the site works opened from
# file:// (site/index.html) as from `mkdocs serve`.  Search needs a server (a web worker, which
# browsers refuse to file:// pages; the theme hides its box there): docs/js/search-note.js says so
# in the header instead.
# The pages of docs/reference/ are generated from the code when the site is built: the hook
# (orchestrator/docgen/hook.py) fills in their markers; api.md is mkdocstrings'.
# Nothing is fetched at build or view time: no web fonts (font: false), no CDN scripts.
site_name: auvsync
site_description: FMI co-simulation of fleets of underactuated AUVs following paths in synchronisation
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guides:
      - Scenarios and runs: guides/scenarios.md
      - Fleets and formations: guides/fleets.md
      - The acoustic network: guides/acoustic-network.md
      - The sea and the vehicles: guides/sea-and-vehicles.md
      - Survey paths and separation: guides/survey-paths.md
      - Watching a run: guides/watching-a-run.md
      - Campaigns: guides/campaigns.md
      - Sensitivity and tuning: guides/studies.md
      - The FMUs in other tools: guides/fmus-in-other-tools.md
      - FMI 3: guides/fmi3.md
      - The C FMUs: guides/c-fmus.md
      - The fleet as one FMU: guides/fleet-as-one-fmu.md
      - When things go wrong: guides/troubleshooting.md
      - Performance: guides/performance.md
  - Reference:
      - Scenario file: reference/scenario.md
      - Commands and options: reference/cli.md
      - FMU variables: reference/fmu-variables.md
      - Python API: reference/api.md
  - For contributors:
      - Architecture: architecture.md

not_in_nav: |
  /campaign/*.md

theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

hooks:
  - orchestrator/docgen/hook.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [., src]
          options:
            docstring_style: google
            preload_modules: [auvsync_orchestrator]
            show_source: false
            show_root_heading: true
            members_order: source
            separate_signature: true
            show_signature_annotations: true

markdown_extensions:
  - attr_list
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

extra_css:
  - css/site.css
extra_javascript:
  - js/search-note.js

extra:
  generator: false  # no "Made with Material" link in the footer

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
