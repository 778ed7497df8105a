site_name: neurobody
site_description: Composable neural blocks, circuits and bodies for embodied chaotic exploration (Shim & Husbands 2015)
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # "a, b, c: ..." entries (several parameters described together) are not griffe's
            # Google style; they read well as they are
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_if_no_docstring: false
            members_order: source
            merge_init_into_class: true
            separate_signature: true
nav:
  - Home: index.md
  - Tutorials:
      - The paper's circuit by hand: tutorial_circuit.md
      - Your own blocks: tutorial_custom_block.md
      - Your own MJCF body: tutorial_mjcf_body.md
      - Coupling matrices, the fused path and gradients: tutorial_networks.md
      - Reinforcement learning through the environment: tutorial_rl.md
  - Reproduction:
      - Claim by claim: reproduction.md
      - Where the paper is under-specified: paper_gaps.md
      - The robots over many seeds: robots_at_scale.md
  - Beyond the paper:
      - Re-adaptation after damage: beyond_paper_damage.md
      - Exploration under noise: beyond_paper_noise.md
      - An evolutionary baseline: beyond_paper_evolution.md
      - A zoo of bodies, one parameter set: zoo.md
      - A Darwinian variant of the learning: beyond_paper_darwinian.md
  - Faults and bad inputs: errors.md
  - API reference:
      - Core: api/core.md
      - Blocks: api/blocks.md
      - Architectures: api/architectures.md
      - Bodies: api/bodies.md
      - Analysis: api/analysis.md
      - Experiments: api/experiments.md
      - TorchRL: api/envs.md
