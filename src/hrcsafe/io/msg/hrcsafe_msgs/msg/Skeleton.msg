# One skeleton measurement of one RGB-D body-tracking camera (hrcsafe.tracking.SkeletonFrame).
#
# Positions are in metres, in the camera's own frame; a joint's orientation is that of the bone
# ending at the joint (same frame).  The joint list is the receiver's skeleton, in its order.

std_msgs/Header header            # stamp: capture time (system clock); frame_id: the camera's frame = camera id
uint32 body                       # the person's body id
string[] joint_names              # the skeleton's joint names, in order
geometry_msgs/Pose[] poses        # per joint: position [m] and orientation (bone ending at the joint), camera frame
float32[] confidence              # per joint in [0, 1]; 0: not tracked (its pose is ignored)
