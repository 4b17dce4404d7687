# The documentation site: `make docs` builds it into site/ (mkdocs build --strict).
# No nav: the navigation is made from the folders of docs/ (index.md, guides/, reference/...).
# The pages of docs/reference/ are generated from the code when the site is built: the hook
# (orchestrator/docgen/hook.py) fills in their markers; api.md is mkdocstrings'.
# Nothing is fetched at build or view time: no web fonts (font: false), no CDN scripts.
site_name: auvsync
site_description: FMI co-simulation of fleets of underactuated AUVs following paths in synchronisation
docs_dir: docs
site_dir: site
strict: true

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
            preload_modules: [orchestrator]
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

extra:
  generator: false  # no "Made with Material" link in the footer

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
