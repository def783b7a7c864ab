site_name: graspopt
site_description: Grasp-force planning for sensorised robot hands (Bicchi, Salisbury & Dario, ICRA 1989, generalised)
docs_dir: docs
site_dir: site
strict: true  # a warning (broken link, bad docstring reference) fails the build
theme:
  name: mkdocs
nav:
  - Home: index.md
  - Command line: cli.md
  - Scene files: scenes.md
  - Your own hand: own_hand.md
  - Closed loop: closed_loop.md
  - Physics (MuJoCo): physics.md
  - Datasets and ranking: dataset.md
  - Scaling out: scale.md
  - Grasp metrics: metrics.md
  - Conventions: conventions.md
  - Physical ranges: ranges.md
  - Architecture: architecture.md
  - Theory: theory.md
  - Decisions: decisions.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
