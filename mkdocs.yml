site_name: tsmrpm
site_description: >-
  Trajectory transfer onto deformable objects by non-rigid registration (TPS-RPM and TSM-RPM),
  and a PyBullet benchmark that reproduces Table I of Tang et al., IROS 2016.
docs_dir: docs
strict: true
# Pages as page.html, so the site opened from disk (file://) follows its links too.
use_directory_urls: false

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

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
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            members_order: source
            show_root_heading: true

# Broken links and anchors are warnings, so `mkdocs build --strict` fails on them.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - The library: library.md
  - The simulation: simulation.md
  - The benchmark: benchmark.md
  - Results:
      - Table I: studies/table1.md
      - The perception study: studies/perception.md
      - Table I with CPD: studies/cpd.md
      - Winding at scale: studies/winding.md
      - Through a depth camera: studies/camera.md
      - Knots and a loop in 3D: studies/knots.md
      - Two engines: studies/engines.md
  - Costs: costs.md
  - Running on Dask: dask.md
  - Gymnasium environments: gym.md
  - Extending the benchmark: extending.md
  - API reference:
      - tsmrpm: api/tsmrpm.md
      - tsmrpm_bench: api/benchmark.md
