# rosdep keys that rosdistro does not define, for the apt path (docs/FOXGLOVE.md).
# One line makes rosdep read this file:
#   echo "yaml file://$PWD/rosdep/wheelarm.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-wheelarm.list && rosdep update
# The version wheelarm is tested with is pinned in requirements/requirements.txt.
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
