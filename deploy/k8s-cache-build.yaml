# Partitioned `carp cache build` as a Kubernetes Indexed Job: each pod builds partition
# $JOB_COMPLETION_INDEX of `completions`; a follow-up `carp cache merge` joins the parts into one
# cache byte-identical to a single-machine build (SPEC §7). Pods are restartable: a rerun resumes.
apiVersion: batch/v1
kind: Job
metadata:
  name: carp-cache-build
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimit: 32
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: carp
          image: carp:latest        # an image with the `carp` binary on PATH
          command: ["/bin/sh", "-c"]
          args:
            - >-
              carp cache build --index /data/cache/index.arrow --maps /data/cache/maps
              --config /config/cache.yaml --out /data/cache.part$(JOB_COMPLETION_INDEX)
              --partition $(JOB_COMPLETION_INDEX)/16 --threads 8
          resources:
            requests: { cpu: "8", memory: 16Gi }
            limits: { memory: 16Gi }
          volumeMounts:
            - { name: data, mountPath: /data }
            - { name: config, mountPath: /config }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: nuplan-data }
        - name: config
          configMap: { name: carp-cache-config }
# Then, once all indices completed:
#   carp cache merge --out /data/cache /data/cache.part0 ... /data/cache.part15
