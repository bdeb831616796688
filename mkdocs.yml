# The documentation site: `mkdocs build --strict` (CI runs it: a broken link or a stale API
# reference fails the build). Pages are the files under docs/; the API pages render docstrings.
site_name: tubeplan
docs_dir: docs
site_dir: build/site
theme:
  name: material
  features: [navigation.sections, content.code.copy]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  links:
    not_found: warn
nav:
  - Home: index.md
  - Using tubeplan:
      - Commands: commands.md
      - Scenario files and maps: scenarios.md
      - Planning: planning.md
      - Results: results.md
      - The library: library.md
  - How it works:
      - Architecture: architecture.md
      - Records: records.md
      - The method: method.md
      - Design notes: design.md
      - Verification: verification.md
      - The paper's reproduction: reproduce.md
      - The rope: rope.md
      - The gain form: gain_form.md
  - API: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            docstring_style: sphinx
            show_root_heading: true
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
