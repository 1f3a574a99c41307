# The documentation site: `mkdocs build --strict` (tests/test_docs.py builds it, warnings as errors).
site_name: ident
site_description: System identification of propellant-sloshing transfer functions from CFD harmonic data
docs_dir: docs
site_dir: site
theme: readthedocs
nav:
  - Home: index.md
  - Quick start: quickstart.md
  - Concepts: concepts.md
  - Data and campaigns: data.md
  - Using the models: using.md
  - Methods: methods.md
  - The paper and its data: paper.md
  - CLI reference: cli.md
  - API reference: api.md
  - Benchmarks: benchmarks.md
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - mkdocs-click
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
