# wentwrongd on Kubernetes (docs/deployment.md): kubectl apply -k
# deploy/k8s/overlays/example, or an overlay of your own over this base.
# Written for kustomize 2.0 and later (Debian's kubectl 1.20 and newer).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - deployment.yaml
  - service.yaml
  - service-headless.yaml
  - hpa.yaml
  - pdb.yaml
  - servicemonitor.yaml
