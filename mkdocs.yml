# The documentation site: `make docs` serves it, `make test` builds it with --strict.
site_name: Merit
site_description: Safe, sample-efficient parameter tuning for robots, as a service.
docs_dir: docs
theme:
  name: material
  font: false  # no web fonts: the site works offline
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
validation:
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Python API: python-api.md
  - REST API:
      - The service: rest-api.md
      - Reference: rest-reference.md
  - Settings: settings.md
  - Exploration defaults: exploration.md
  - Workers and tasks: workers.md
  - Dashboard: dashboard.md
  - Integrations:
      - Optuna sampler: integrations/optuna.md
      - Ray Tune searcher: integrations/ray.md
  - Benchmarks:
      - Overview: benchmarks/index.md
      - paper-1d: benchmarks/paper-1d.md
      - pd: benchmarks/pd.md
      - grasp: benchmarks/grasp.md
      - peers: benchmarks/peers.md
      - bbob: benchmarks/bbob.md
      - gym: benchmarks/gym.md
      - optuna: benchmarks/optuna.md
      - latency: benchmarks/latency.md
      - service: benchmarks/service.md
      - isolation: benchmarks/isolation.md
      - hetero: benchmarks/hetero.md
      - replay: benchmarks/replay.md
  - Reliability: reliability.md
  - Deployment: deployment.md
  - Architecture:
      - Overview: architecture.md
      - Internal interfaces: INTERFACES.md
  - History of the defaults: PEERS-HISTORY.md
