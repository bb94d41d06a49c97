# IRB 1200 work cell on a full ROS 2 Jazzy install. Build from the repository root:
#   docker build -f docker/Dockerfile -t irb1200-cell .
#   docker run --rm -v "$PWD/runs:/ws/runs" irb1200-cell          # runs the mission
#   docker run --rm -p 8765:8765 irb1200-cell ros2 run irb1200_bringup irb1200 up --foxglove \
#       --set foxglove_server.address=0.0.0.0                       # live in Foxglove: ws://localhost:8765
FROM ros:jazzy

# The same pinned Python dependencies as `make`, beside the image's ROS (Pinocchio from pip).
WORKDIR /ws
COPY requirements.txt /ws/requirements.txt
RUN apt-get update && apt-get install -y --no-install-recommends python3-pip python3-venv \
    && rm -rf /var/lib/apt/lists/* \
    && python3 -m venv --system-site-packages /ws/.venv \
    && /ws/.venv/bin/pip install --no-cache-dir -r requirements.txt

# The same colcon build as `make`, with the venv's Python.
COPY ros2_ws /ws/ros2_ws
RUN . /opt/ros/jazzy/setup.sh && cd /ws/ros2_ws \
    && PATH=/ws/.venv/bin:$PATH colcon build --base-paths src --packages-ignore tf2_msgs  # the image has tf2_msgs

# ros2 run / the irb1200 CLI from the workspace; the venv's prefix stays on AMENT_PREFIX_PATH.
RUN printf '%s\n' '. /opt/ros/jazzy/setup.sh' '. /ws/ros2_ws/install/setup.sh' \
    'export AMENT_PREFIX_PATH=$AMENT_PREFIX_PATH:/ws/.venv' 'export PATH=/ws/.venv/bin:$PATH' > /ws/env.sh
ENTRYPOINT ["/bin/bash", "-c", ". /ws/env.sh && exec \"$@\"", "--"]
CMD ["ros2", "run", "irb1200_bringup", "irb1200", "mission"]
