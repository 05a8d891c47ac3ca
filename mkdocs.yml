# The documentation site: `make docs` builds it into site/ (CI: mkdocs build --strict).
# The reference pages (task, scene, templates, CLI, lint rules) are generated at build time
# by the hook docs/gen_ref.py from the schemas, template headers, typer app and rule registry.
# Why mkdocs-material rather than Sphinx: the pages are Markdown, as the README's sections
# were (moved as they stood), GitHub renders the same files, a hook adds generated pages
# without a plugin, and --strict fails the build on a broken link or a warning.
site_name: CoStream
site_description: A declarative task compiler and compliant runtime for contact-rich robot manipulation
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  gen_ref.py
  __pycache__/
hooks:
  - docs/gen_ref.py
validation:
  # a page not in the nav is reported, not fatal: other work adds pages to docs/ too
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [docs, .]
      check_paths: true
  - pymdownx.details
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            show_source: false
            show_root_heading: true
            heading_level: 2
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Your first task: tutorial/index.md
  - Writing tasks:
      - Conventions: conventions.md
      - Task file reference: reference/task.md
      - Scene file reference: reference/scene.md
      - Template reference: reference/templates.md
      - Examples: examples.md
      - Linting task files: lint.md
      - Drafting with an LLM: draft.md
  - Running:
      - Commands: commands.md
      - What a run shows: run-output.md
      - Trying the behaviors: behaviors.md
      - Running on a Franka: robot.md
      - Trusting a plan: trust.md
  - How it works:
      - The plan: plan.md
      - The control tick: control-tick.md
      - Insertions and the arm's path: insertion.md
      - Layout: layout.md
      - Python API: reference/api.md
  - Evaluation:
      - Honest evaluation: evaluation.md
      - Results: results/index.md
      - Earlier measurements: results/history.md
      - Task families: families.md
      - Benchmarks: benchmarks.md
  - Reference:
      - CLI: reference/cli.md
      - Lint rules: reference/lint-rules.md
  - Changelog: changelog.md
