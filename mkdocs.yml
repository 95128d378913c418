site_name: influence-study
site_description: A platform for studying how robots influence people over long-term, repeated interaction
docs_dir: docs
site_dir: site
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
nav:
  - Home: index.md
  - Guides:
      - Experimenters: experimenters.md
      - Analysts: analysts.md
      - Deployment: deployment.md
  - The science:
      - Models and settings: science.md
      - Predictions: predictions.md
      - Reproducing the paper: reproducing.md
      - "The claims, one run": reproduce/claims.md
  - Benchmarks: benchmarks.md
  - Reference: reference.md
  - Architecture: architecture.md
  - Decisions:
      - decisions/index.md
      - decisions/0001-a-study-s-configuration-stored-once.md
      - decisions/0002-solving-eq.md
      - decisions/0003-the-settings.md
      - decisions/0004-belief-entropy-and-the-belief-human.md
      - decisions/0005-simulated-humans.md
      - decisions/0006-calibration.md
      - decisions/0007-the-simulation-experiment.md
      - decisions/0008-speed-without-changing-a-number.md
      - decisions/0009-serving-and-testing.md
      - decisions/0010-live-drives-across-workers.md
      - decisions/0011-statistics-results.md
      - decisions/0012-the-paper-in-one-command.md
      - decisions/0013-power-and-positive-controls.md
      - decisions/0014-experimenters-and-their-data.md
      - decisions/0015-recruitment-allocation-and-exits.md
      - decisions/0016-a-study-a-lab-can-run-the-choices.md
      - decisions/0017-serving-from-several-hosts-the-choices.md
      - decisions/0018-the-journey-the-command-line-and-the-docs-issue-30.md
