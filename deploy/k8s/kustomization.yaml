# kubectl apply -k deploy/k8s               (into the current namespace)
# kubectl apply -k deploy/k8s -n robots     (or another one)
# Point at your registry's image without editing the manifests:
#   cd deploy/k8s && kustomize edit set image localhost/mugshot=REGISTRY/mugshot:TAG
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - writer.yaml
  - replicas.yaml
images:
  - name: localhost/mugshot
    newTag: latest
