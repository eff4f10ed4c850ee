<!-- wentwrong-ros-bridge on a robot (docs/ros.md, "A launch file"):
     roslaunch finds the program in a package folder "wentwrong" on
     ROS_PACKAGE_PATH holding clients/ros/package.xml and the program. For a
     bag played with its clock, also set /use_sim_time to true. -->
<launch>
  <arg name="servers" default="wentwrongd-a.local:50051,wentwrongd-b.local:50051"/>
  <arg name="mapping" default="$(dirname)/baxter_mapping.json"/>
  <node name="wentwrong_bridge" pkg="wentwrong" type="wentwrong-ros-bridge"
        output="screen" required="true">
    <param name="mapping" value="$(arg mapping)"/>
    <param name="servers" value="$(arg servers)"/>
    <!-- TLS and a bearer token (docs/security.md); leave out for plaintext -->
    <param name="tls_ca" value="/etc/wentwrong/ca.pem"/>
    <param name="token_file" value="/etc/wentwrong/robot.token"/>
    <param name="stale_after" value="2.0"/>
    <param name="idle_end" value="10.0"/>
  </node>
</launch>
