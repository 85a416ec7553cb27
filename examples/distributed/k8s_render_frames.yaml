# A Kubernetes Indexed Job rendering a camera path: pod I of 16 renders frames I, I+16, ... with
# `cutrace render --shard auto/16` (the index from JOB_COMPLETION_INDEX, the count given here: keep
# it equal to `completions`). Frames already in /data/frames are skipped, so a pod restarted after a
# failure renders only what is missing. /data is a shared volume holding the scene, the camera path
# and (optional) the structure built once with `cutrace build`.
apiVersion: batch/v1
kind: Job
metadata:
  name: cutrace-frames
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 4
  backoffLimit: 6
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: render
          image: cutrace:latest  # an image with the cutrace executable on its PATH
          command: ["cutrace", "render", "/data/scene.obj", "--frames", "/data/cameras.json", "--shard", "auto/16",
                    "--structure", "/data/scene.ctstruct", "--device", "auto", "-q", "-o", "/data/frames/frame_%05d.exr"]
          resources:
            limits:
              nvidia.com/gpu: 1
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: cutrace-data
