# The documentation site: `pip install -e '.[docs]' && mkdocs build --strict` (in .ci/run).
# Everything a page needs is served with it: no web fonts (font: false), no script or
# stylesheet from another host; the reference pages are written at build time from the
# code itself (scripts/docs_hooks.py), so they cannot drift from it.
site_name: toldesign
site_description: Joint-tolerance design for robot manipulators
docs_dir: docs
strict: true
use_directory_urls: false  # the built site opens from file:// too
exclude_docs: |
  *.py
theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    scheme: default
hooks:
  - scripts/docs_hooks.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            extensions:
              - scripts/griffe_doctests.py:DoctestFences
            show_source: false
            show_root_heading: true
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
extra:
  generator: false  # no footer link to Material's site
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - concepts/index.md
      - Envelopes: concepts/envelopes.md
      - Semantics: concepts/semantics.md
      - Workspaces: concepts/workspaces.md
      - Allocations: concepts/allocations.md
      - Certification: concepts/certification.md
      - Proofs: concepts/proofs.md
  - Commands:
      - commands/index.md
      - list: commands/list.md
      - init: commands/init.md
      - show: commands/show.md
      - analyze: commands/analyze.md
      - solve: commands/solve.md
      - validate: commands/validate.md
      - prove: commands/prove.md
      - check-proof: commands/check-proof.md
      - yield: commands/yield.md
      - reproduce: commands/reproduce.md
      - cache: commands/cache.md
      - check: commands/check.md
      - domain: commands/domain.md
      - report: commands/report.md
      - pareto: commands/pareto.md
      - map: commands/map.md
      - study: commands/study.md
      - serve: commands/serve.md
      - keys: commands/keys.md
  - Guides:
      - The UR5e's encoders and link lengths: guides/ur5e-design.md
      - What tolerance engineers ask: guides/engineer-questions.md
      - Design studies: guides/studies.md
      - Figures that read on their own: guides/figures.md
      - Bundled problems: guides/bundled-problems.md
      - The industrial arms: robots.md
      - Cost models of the UR5e design: costs.md
  - Reference:
      - Problem files: reference/problem-files.md
      - Problem-file schema: reference/problem-schema.md
      - Study-file schema: reference/study-schema.md
      - HTTP service: reference/service.md
      - HTTP API (OpenAPI): reference/http-api.md
      - Python API: reference/python-api.md
  - Benchmarks: benchmarks.md
  - The paper:
      - Reproduction: paper.md
      - Findings: paper-findings.md
  - Development: development.md
  - Mutation testing: mutation-testing.md
  - Changelog: changelog.md
