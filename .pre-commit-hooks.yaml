# pre-commit hooks for other repositories that keep CoStream task specs:
#   repos:
#     - repo: <this repository>
#       rev: <tag>
#       hooks:
#         - id: costream-lint
- id: costream-lint
  name: costream lint
  description: Schema, semantic and compile checks of CoStream task specs (rules CS000-CS119; costream lint --list-rules).
  entry: costream lint
  language: python
  files: (^|/)(task|[^/]+\.task)\.ya?ml$
  types: [yaml]
