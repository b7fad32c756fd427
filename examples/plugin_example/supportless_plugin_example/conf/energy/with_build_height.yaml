# The default objective plus the plugin's build_height term:
#   supportless run energy=with_build_height
defaults:
  - default
  - _self_
label: with_build_height
terms:
  build_height:
    weight: 0.05
    enabled: true
    params:
      normalize: true
