site_name: voxperm
site_description: Directional permeability of granular sediments and rocks from voxel images
docs_dir: docs
site_dir: site
theme: readthedocs
strict: true
nav:
  - Home: index.md
  - Guides:
      - from a CT scan to a tensor: guide/ct.md
      - solve, info and view: guide/solve.md
      - pack: guide/pack.md
      - compact: guide/compact.md
      - rasterize and solve-packing: guide/rasterize.md
      - pnm and compare: guide/pnm.md
      - study: guide/study.md
      - calibrate: guide/calibrate.md
      - the PETSc backend: guide/petsc.md
  - Conventions and file formats: formats.md
  - The method: method.md
  - Verification: verification.md
  - Benchmarks: benchmarks.md
  - Performance notes: performance.md
  - The paper's study: paper.md
  - Notebooks:
      - A CT scan, step by step: notebooks/ct_walkthrough.ipynb
      - FD against PNM on sphere packs: notebooks/fd_vs_pnm_spheres.ipynb
      - FD against PNM on CT rock: notebooks/fd_vs_pnm_ct.ipynb
  - Python API: api.md
  - Contributing: contributing.md
  - Development notes: development.md
plugins:
  - search
  - mkdocs-jupyter:
      execute: false          # rendered with the outputs stored in examples/ (a small run)
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
