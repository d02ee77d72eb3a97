# The user guide and API reference: `mkdocs build --strict` (tests/test_docs.py runs it in CI).
site_name: sctm-cosim
site_description: The switching computed torque method for underactuated manipulators, as FMI 2.0 and 3.0 co-simulation FMUs and a DEAP genetic algorithm
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - content.code.copy
nav:
  - Home: index.md
  - User guide: guide.md
  - API reference: api.md
  - Fidelity: FIDELITY.md
  - Reproduction: REPRODUCTION.md
  - Energy and chattering: PARETO.md
  - Reliability: RELIABILITY.md
  - Benchmarks: BENCHMARKS.md
  - How far from optimal: BOUND.md
  - Studies: STUDIES.md
  - Obstacle shapes: OBSTACLES.md
  - Online policy: POLICY.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
