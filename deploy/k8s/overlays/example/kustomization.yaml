# An example overlay: its own namespace, an image from a registry, more
# room per pod and a wider autoscaling range. Copy it for your cluster.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: robots
bases:
  - ../../base
resources:
  - namespace.yaml
images:
  - name: wentwrongd
    newName: registry.example.com/wentwrong/wentwrongd
    newTag: "1.0.0"
patchesStrategicMerge:
  - deployment-patch.yaml
  - hpa-patch.yaml
