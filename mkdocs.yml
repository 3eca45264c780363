# pincal's documentation: `pip install ".[docs]" && mkdocs build --strict` (docs/development.md).
# MkDocs because the pages are Markdown like the README, --strict fails on broken links and
# anchors, and mkdocstrings-python reads pincal's Google-style docstrings as they are.
site_name: pincal
site_description: Kinematic calibration of serial robots for Pinocchio
docs_dir: docs
theme:
  name: readthedocs
  navigation_depth: 3
hooks:
  - docs/hooks.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  not_found: warn
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            heading_level: 3
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Calibrating from Python: guide/python.md
      - Robots and the embedded data: guide/robots-and-data.md
      - Measurement files: guide/measurement-files.md
      - Laser-tracker workflows: guide/tracker-workflows.md
      - Calibration without a tracker: guide/tracker-free.md
      - Command line: guide/command-line.md
      - The calibrated robot out: guide/calibrated-robot-out.md
      - A calibrated robot in ROS: guide/ros.md
      - Compensation: guide/compensation.md
      - The view: guide/view.md
      - Joint compliance: guide/compliance.md
      - What pincal promises: guide/promises.md
  - The method: method.md
  - Benchmarks: benchmarks.md
  - Reference:
      - report.json: reference/report-json.md
      - Sidecar format: reference/sidecar.md
      - CSV formats: reference/csv-formats.md
      - Package layout: reference/layout.md
      - "API: foundation": reference/api/foundation.md
      - "API: kinematics": reference/api/kinematics.md
      - "API: measurements": reference/api/measurements.md
      - "API: identification": reference/api/identification.md
      - "API: output": reference/api/output.md
      - "API: view": reference/api/view.md
      - "API: cli": reference/api/cli.md
  - Development: development.md
