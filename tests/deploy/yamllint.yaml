# yamllint's rules for the repository's YAML: tests/deploy runs it on every
# tracked .yaml and .yml file (yamllint -c tests/deploy/yamllint.yaml).
extends: default
rules:
  line-length:
    max: 100
  document-start: disable
  truthy:
    check-keys: false
  comments:
    min-spaces-from-content: 1
