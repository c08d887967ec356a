# For design repositories: run `toldesign check` on the problem files a commit changes.
#   repos:
#     - repo: <this repository's URL>
#       rev: <a tag or commit>
#       hooks:
#         - id: toldesign-check
- id: toldesign-check
  name: toldesign check (problem files' [[expect]])
  description: Holds every expectation of the changed problem files; fails if one does not hold.
  entry: toldesign check
  language: python
  files: \.toml$
  exclude: ^studies/
  pass_filenames: true
  require_serial: true
