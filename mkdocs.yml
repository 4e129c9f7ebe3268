# The documentation site: `mkdocs build --strict` (pip install -e ".[docs]"), `mkdocs serve` to
# preview. The navigation is docs/.nav.yml (mkdocs-awesome-nav): every page under docs/guide/
# is listed under "Guides" without editing it. Nothing is fetched at build or view time (no
# web fonts, no CDN scripts): the site works offline.
site_name: dfswarm
site_description: Cooperative control of swarms of autonomous vehicles with descriptor functions
docs_dir: docs
site_dir: site
repo_name: dfswarm
edit_uri: ""

theme:
  name: material
  font: false                 # the system's fonts: no request to a font service
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.suggest
    - toc.follow
  palette:
    - scheme: default
      primary: indigo
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      primary: indigo
      toggle: {icon: material/brightness-4, name: Light mode}

extra_css:
  - stylesheets/extra.css

plugins:
  - search
  - awesome-nav
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            filters: ["!^_"]
            heading_level: 3

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.inlinehilite

# run outputs kept under docs/ for the pages to show (comparison.md: a compare run's table)
not_in_nav: |
  compare/*/comparison.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
