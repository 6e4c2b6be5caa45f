# The thesis's figures the learning benchmark's report sets beside its own: its tables
# "static" and "dynamic" without complex scenarios, the rows of the models trained on clean
# audio, Replica's columns and Matterport3D's. Each model's six figures, in percent:
# heard SPL (DSPL on the dynamic task), SR, SNA (DSNA), then the same on unheard sounds.
setting: full models, 7.5M PPO steps
# Each embedded scene family stands in for one of the thesis's datasets.
families:
  replica_like:
    dataset: Replica
    static:
      AV-Nav: [54.1, 73.9, 30.3, 34.1, 51.1, 16.7]
      AV-WaN: [64.5, 91.2, 49.1, 27.3, 42.5, 20.4]
      DAV-Nav: [71.9, 85.9, 53.7, 48.6, 63.6, 35.4]
    dynamic:
      AV-Nav: [44.0, 69.5, 14.6, 22.3, 35.0, 7.5]
      AV-WaN: [56.6, 88.8, 33.3, 23.9, 38.7, 13.9]
      DAV-Nav: [62.4, 93.1, 33.6, 23.1, 36.0, 12.4]
  mp3d_like:
    dataset: Matterport3D
    static:
      AV-Nav: [53.7, 69.8, 30.2, 28.3, 38.2, 14.8]
      AV-WaN: [55.4, 81.4, 44.0, 39.6, 56.6, 31.1]
      DAV-Nav: [66.2, 86.7, 48.5, 46.3, 60.6, 33.8]
    dynamic:
      AV-Nav: [39.9, 70.1, 16.4, 21.8, 38.7, 8.8]
      AV-WaN: [57.9, 85.8, 34.9, 26.2, 38.4, 16.0]
      DAV-Nav: [63.9, 95.0, 36.7, 29.9, 46.3, 17.6]
