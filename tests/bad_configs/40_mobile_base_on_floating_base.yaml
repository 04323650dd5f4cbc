# expect: :3: robot: robot 'solo12' has a floating base
# expect: mobile_base puts a fixed-base robot on a planar base
robot: {name: solo12, mobile_base: true}
tasks: [{type: posture}]
