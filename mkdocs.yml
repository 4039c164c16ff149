# The documentation site: `mkdocs build --strict` (CI), `mkdocs serve` (a live preview at http://127.0.0.1:8000).
# Pages are docs/*.md; the hooks generate the integrator table, the gallery's movies and the course pages.
site_name: inertia
site_description: Particle-based physics animation after Bridson's CS533D notes
docs_dir: docs
site_dir: site
use_directory_urls: false        # the built site opens from site/index.html, offline

theme:
  name: material
  font: false                    # no web fonts: nothing is fetched from a CDN
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      toggle: { icon: material/weather-night, name: Dark }
    - scheme: slate
      toggle: { icon: material/weather-sunny, name: Light }

exclude_docs: |
  hooks/

hooks:
  - docs/hooks/integrators_table.py
  - docs/hooks/gallery.py
  - docs/hooks/course.py

plugins:
  - search
  - offline                      # search works from file:// too (Material's built-in plugin)
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            docstring_options: { warn_missing_types: false }   # the types are in the signatures
            members_order: source
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            heading_level: 3
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            filters: ["!^_"]

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc: { permalink: true }
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: README.md
  - Getting started: getting-started.md
  - Gallery: gallery.md
  - Scene format: scene-format.md
  - Integrators: integrators.md
  - Forces: forces.md
  - Collisions and contact: collisions.md
  - Implicit solvers: implicit-solvers.md
  - Outputs and exports: outputs.md
  - Command line: cli.md
  - inertia live: live.md
  - Python:
      - Using inertia from Python: python.md
      - Your own force and integrator: extending.md
      - API reference: api.md
  - The course:
      - course.md
      - Test equations: course/test-equations.md
      - Stiffness and the mixed methods: course/stiffness.md
      - Springs: course/springs.md
      - Orbits and mutual gravity: course/orbits.md
      - Drag and wind: course/drag-wind.md
      - Collisions and contact: course/collisions.md
      - Repulsion forces: course/repulsion.md
  - The seed's notes: seed.md
  - Benchmarks: benchmarks.md
  - What inertia promises: promises.md
  - Sweeps: sweeps.md
  - Reference sheets:
      - Integrators: reference/integrators.md
      - Benchmark scenes: reference/benchmark-scenes.md
