# IRB 1200 work cell on a full ROS 2 Jazzy install. Build from the repository root:
#   docker build -f docker/Dockerfile -t irb1200-cell .
#   docker run --rm -v "$PWD/runs:/ws/runs" irb1200-cell          # runs the mission
#   docker run --rm -p 8765:8765 irb1200-cell ros2 run irb1200_bringup irb1200 up --foxglove \
#       --set foxglove_server.address=0.0.0.0                       # live in Foxglove: ws://localhost:8765
FROM ros:jazzy

WORKDIR /ws
COPY ros2_ws/src /ws/ros2_ws/src
# ROS comes from the image, and every dependency the packages declare from rosdep (Pinocchio,
# numpy, PyYAML, matplotlib, the message packages): one ROS in the image, the apt one.
RUN apt-get update && rosdep update --rosdistro jazzy \
    && rosdep install --from-paths ros2_ws/src --ignore-src --skip-keys tf2_msgs -y \
    && apt-get install -y --no-install-recommends python3-venv \
    && rm -rf /var/lib/apt/lists/*

# pip brings only what has no rosdep key, in a venv that sees the system's (ROS's) packages.
COPY requirements-pip.txt /ws/requirements-pip.txt
RUN python3 -m venv --system-site-packages /ws/.venv \
    && /ws/.venv/bin/pip install --no-cache-dir -r requirements-pip.txt

# The same colcon build as `make`, with the venv's Python; the image has tf2_msgs.
RUN . /opt/ros/jazzy/setup.sh && cd /ws/ros2_ws \
    && PATH=/ws/.venv/bin:$PATH colcon build --base-paths src --packages-ignore tf2_msgs

RUN printf '%s\n' '. /opt/ros/jazzy/setup.sh' '. /ws/ros2_ws/install/setup.sh' \
    'export PATH=/ws/.venv/bin:$PATH' > /ws/env.sh
ENTRYPOINT ["/bin/bash", "-c", ". /ws/env.sh && exec \"$@\"", "--"]
CMD ["ros2", "run", "irb1200_bringup", "irb1200", "mission"]
