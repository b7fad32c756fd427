# The plugin's optimizer: supportless run optimizer=random_search
name: random_search
label: random_search
options:
  batch_size: 32
